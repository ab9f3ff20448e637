# Where data, figures and the MLflow store live. Relative to the directory the command runs in
# (Hydra 1.3 with version_base="1.3" does not change it), unless DAMPERML_ROOT is set; the code
# resolves these to absolute paths, so parallel Hydra jobs agree. Kept free of ${hydra:...}
# interpolations because DVC composes this config without a Hydra runtime.
root_dir: ${oc.env:DAMPERML_ROOT,.}
data_dir: ${paths.root_dir}/data
raw_dir: ${paths.data_dir}/raw
features_dir: ${paths.data_dir}/features
figures_dir: ${paths.root_dir}/figures
