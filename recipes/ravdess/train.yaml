# Single-corpus recipe for ravdess (same model and features as recipes/aggregate/train.yaml).
# Train:     ser-train recipes/ravdess/train.yaml             -> runs/ravdess/model.npz
# Evaluate:  python recipes/protocols.py loso --corpus ravdess --config recipes/ravdess/train.yaml
data:
  train: [data_manifests/ravdess.jsonl]
  val_fraction: 0.2
features: {decimate: 4, clip: 6.0, trim_margin: 10}
normalization: {mode: speaker, prior_frames: 3000, stream_prior_frames: 300, mean_weight: 1.0,
                file_switch_frames: 1000}
augment: {copies: 2}
model: {hidden: 128, layers: 2, dropout: 0.3, pooling: attention, input_stats: true}
tasks: {arousal: 1.0, gender: 0.1, valence: 0.1, naturalness: 0.1}
train: {epochs: 20, batch_size: 32, lr: 0.002, patience: 4, aux_decay: 0.5, ensemble: 3,
        file_ensemble: 3, seed: 0,
        threads: 1}
anchor: {weight: 0.5, c: 0.01, prior_utterances: 1}
output: runs/ravdess
