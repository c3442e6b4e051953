# Five corpora: RAVDESS, EmoDB, EMOVO, ASED (Amharic), emotiontts sample (Korean) (issue 21).
# The same recipe as train.yaml (three corpora) but for the data and train.epoch_items.
# Needs one data root holding all five corpus folders (data_manifests/README.md):
# Train:  SER_DATA_ROOT=ROOT ser-train recipes/aggregate/train5.yaml
data:
  train:
    - data_manifests/ravdess.jsonl
    - data_manifests/emodb.jsonl
    - data_manifests/emovo.jsonl
    - data_manifests/ased.jsonl
    - data_manifests/emotiontts.jsonl
  exclude_speakers:        # the session bench's report speakers (bench/bench_sessions.py
                           # --speakers report: the first 8 of each corpus's report half,
                           # all 7 of emotiontts's),
                           # never heard, so the bench and held-out ser-eval still have them
    - ased_04
    - ased_06
    - ased_11
    - ased_20
    - ased_23
    - ased_26
    - ased_28
    - ased_30
    - emotiontts_emb
    - emotiontts_emg
    - emotiontts_nea
    - emotiontts_nec
    - emotiontts_nee
    - emotiontts_nem
    - emotiontts_neo
  val_fraction: 0.2        # whole speakers per corpus held out for early stopping + calibration
features:
  decimate: 4              # 4 x 10 ms frames averaged into one 40 ms LSTM step
  clip: 6.0
  trim_margin: 10          # trim the silence at a file's ends, keeping 100 ms (the VAD does this in
                           # deployment): LOSO ensembles RAVDESS 89.3 vs 87.6, EMOVO 78.1 vs 74.9
normalization:
  mode: speaker            # unsupervised per-speaker z-norm (per stream in deployment)
  prior_frames: 3000       # training: shrink small speaker groups towards the global stats
  stream_prior_frames: 300   # exported per-stream prior (stream protocol: 300 >= 1000 in every run, 3000 worst)
  file_switch_frames: 1000   # fewer frames of a speaker heard besides the utterance: the file members answer
  mean_weight: 1.0
augment:
  copies: 2                # two perturbed copies per file: speed 0.9-1.1, gain +-6 dB, noise 10-30 dB SNR
                           # (LOCO ensembles 83.0 / 83.3 / 84.3 against 81.1-83.3 with one; three: worse on EMOVO)
model:
  hidden: 128
  layers: 2
  dropout: 0.3
  pooling: attention
  input_stats: true       # heads also see the utterance mean/std of the input (skip path)
tasks:                     # multi-task: LOCO mean over seeds 0,1 ties arousal-only (80.35 both)
  arousal: 1.0
  gender: 0.1
  valence: 0.1
  naturalness: 0.1
train:
  epochs: 20
  epoch_items: 5400        # an epoch draws 5400 of the ~12 000 training items afresh: what one
                           # epoch of the three corpora cost (5349 items), so early stopping
                           # looks as often as it did there
  batch_size: 32
  lr: 0.002
  patience: 4
  aux_decay: 0.5           # auxiliary weights x0.5 per epoch (MODEL_CARD.md)
  ensemble: 3              # members with seeds 0, 1, 2, each early-stopped on its own speakers;
                           # probabilities averaged (LOCO: 84.1 against 81.1 for one member)
  file_ensemble: 3         # + 3 file members: every file normalised alone, validated on held-out
                           # files; they answer lone files and young streams (MODEL_CARD.md)
  seed: 0
  threads: 1
anchor:                    # linear SVM on speaker-z functionals, fused where the speaker is known
  weight: 0.5              # its share of P(high) (LOSO 6 folds: RAVDESS 90.2 against 88.7, MODEL_CARD.md)
  c: 0.01
  prior_utterances: 1      # a stream's functional statistics start from the training ones, as one utterance
output: runs/aggregate5
