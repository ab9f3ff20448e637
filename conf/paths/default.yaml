# Absolute paths, so Hydra jobs (whose cwd may differ) agree on where data and the store are.
root_dir: ${oc.env:DAMPERML_ROOT,${hydra:runtime.cwd}}
data_dir: ${paths.root_dir}/data
raw_dir: ${paths.data_dir}/raw
features_dir: ${paths.data_dir}/features
figures_dir: ${paths.root_dir}/figures
