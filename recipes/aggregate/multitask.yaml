# Multi-task variant of train.yaml (arousal + valence + naturalness + gender heads).
# Gave the "LSTM multi" rows of ser/assets/MODEL_CARD.md (constant weights; worse than
# arousal-only on LOCO). The shipped train.yaml uses smaller, decaying auxiliary weights.
# Train:  ser-train recipes/aggregate/multitask.yaml
data:
  train:
    - data_manifests/ravdess.jsonl
    - data_manifests/emodb.jsonl
    - data_manifests/emovo.jsonl
  val_fraction: 0.2        # whole speakers per corpus held out for early stopping + calibration
features:
  decimate: 4              # 4 x 10 ms frames averaged into one 40 ms LSTM step
  clip: 6.0
normalization:
  mode: speaker            # unsupervised per-speaker z-norm (per stream in deployment)
  prior_frames: 3000       # shrink small groups / young streams towards the global stats
  mean_weight: 1.0
augment:
  copies: 1                # one perturbed copy per file: speed 0.9-1.1, gain +-6 dB, noise 10-30 dB SNR
model:
  hidden: 128
  layers: 2
  dropout: 0.3
  pooling: attention
  input_stats: true       # heads also see the utterance mean/std of the input (skip path)
tasks:
  arousal: 1.0
  gender: 0.1
  valence: 0.3
  naturalness: 0.3
train:
  epochs: 20
  batch_size: 32
  lr: 0.002
  patience: 4
  seed: 0
  threads: 1
output: runs/aggregate-multitask
