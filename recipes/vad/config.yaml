# Training the shipped VAD GMMs (ser/assets/vad_gmm.npz): python recipes/vad/train_vad.py
seed: 7
# speakers whose frames fit the GMMs; RAVDESS actors 1-7 are held out
# (1: benchmark speaker, 2-6: benchmark babble, 7: dev set that picks the threshold)
ravdess_actors: [8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24]
emodb_speakers: ["03", "08", "09", "10", "11", "12", "13", "14", "15", "16"]
emovo_speakers: [f1, f2, f3, m1, m2, m3]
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
dev_conditions: [[none, null], [white, 10], [white, 5], [white, 0], [pink, 10], [pink, 5], [pink, 0],
                 [babble, 10], [babble, 5], [motor, 5], [fan, 5]]
