# One section per stage (validated by schemas/params/*); dvc.yaml lists the exact keys used.
paths:
  raw: data/raw
  truth: data/truth
  markers: data/markers.parquet
  demos: data/demos
  filtered: data/filtered
  aligned: data/aligned
  normalised: data/normalised
  augmented: data/augmented
  models: models
  dvclive: dvclive
  eval: eval
  reports: reports

scene:
  up_axis: y
