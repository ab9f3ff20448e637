# @package _global_
# MLflow tracking (damperml.tracking, docs/models.md). Global package: this group also registers
# the Hydra callback that makes a multirun one parent MLflow run with a child per job, and holds
# the settings of damperml-evaluate.
tracking:
  # Absolute, so every Hydra job (and joblib worker) writes the same store.
  # The environment variable MLFLOW_TRACKING_URI overrides it (e.g. http://127.0.0.1:5000).
  uri: sqlite:///${paths.root_dir}/mlflow.db
  artifact_location: ${paths.root_dir}/mlartifacts   # for experiments created by damperml
  experiment_name: damperml
  run_name: ${model.name}
  log_model: true                                   # log the trained model (artifact "model")
  registered_model_name: damperml-${model.name}     # null: log the model but do not register
  metrics_flush_every: 25                           # epochs of metrics per SQLite write

evaluate:
  # damperml-evaluate evaluate.model_uri=models:/damperml-mlp1/1 features.version=<version>
  model_uri: null          # runs:/<run id>/model, models:/<name>/<version>, or a bare run id
  subset: all              # all | train | val | test (subsets from the split config)
  output_dir: null         # null: the Hydra job's output directory
  log_to_mlflow: true      # also log the scoring as an MLflow evaluation run

hydra:
  callbacks:
    mlflow_sweep:
      _target_: damperml.tracking.MLflowSweepCallback
      job_names: [train]
