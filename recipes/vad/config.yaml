# Training the shipped VAD GMMs (ser/assets/vad_gmm.npz): python recipes/vad/train_vad.py
seed: 7
# speakers whose frames fit the GMMs: the wearer gate's TUNE speakers (bench/playroom.py).
# Held out: RAVDESS actors 1-7 (1: benchmark speaker, 2-6: benchmark babble, 7: dev set that
# picks the decision) and the playroom bench's REPORT speakers (RAVDESS 13-24, EmoDB 11-16,
# EMOVO f2, f3, m2, m3), so bench_wearer reports the VAD on voices it never saw
ravdess_actors: [8, 9, 10, 11, 12]
emodb_speakers: ["03", "08", "09", "10"]
emovo_speakers: [f1, m1]
sessions: 80            # one speaker each, noise drawn per session
files_per_session: 12
gap_seconds: [0.2, 3.0]
# noise kind -> weight; "none" is clean speech
noises: {none: 5, white: 2, pink: 2, brown: 1, babble: 3, motor: 2, fan: 2}
snr_db: [-5.0, 35.0]    # uniform
gain_db: [-35.0, 0.0]   # overall level, so level does not matter
components: 16          # per GMM, full covariance
max_frames_per_class: 200000
# dev tuning: grids of (past, future) context frames and thresholds, noisy and clean
contexts: [[3, 3], [5, 5], [6, 4], [8, 4], [10, 5]]
clean_contexts: [[0, 0], [1, 1], [2, 2], [3, 3], [4, 4], [5, 5], [3, 2], [2, 1]]
thresholds: [-4.0, -3.0, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
dev_conditions: [[none, null], [white, 30], [white, 20], [white, 10], [white, 5], [white, 0],
                 [pink, 30], [pink, 20], [pink, 10], [pink, 5], [pink, 0],
                 [babble, 20], [babble, 10], [babble, 5], [motor, 5], [fan, 5]]
# peak-over-floor spans (natural log units) over which the noisy settings blend into the clean
# ones; the one with the best tuned dev F1 is kept
dyn_ranges: [[8.0, 12.0], [6.0, 10.0]]
# edge rule: a speech frame needs a frame with speech-band SNR >= edge_snr (natural log)
# within edge_context (past, future) frames, in recordings whose peak-over-floor range is
# >= edge_dyn (about 20 dB SNR and cleaner); tried after the thresholds, kept if it helps
edge_contexts: [[2, 2], [3, 3], [2, 4]]
edge_snrs: [0.25, 0.5, 0.75, 1.0]
edge_dyns: [3.0, 4.0, 5.0]
