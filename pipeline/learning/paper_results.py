"""Figures published in Kulecki & Belter, "Improving Machine Learning-Based Robot Self-Collision Checking
with Input Positional Encoding", Foundations of Computing and Decision Sciences 50(3), 2025,
doi:10.2478/fcds-2025-0015. Transcribed from the paper; shown beside our results, labelled as the paper's.
"""

CITATION = "Kulecki & Belter, FCDS 50(3), 2025, doi:10.2478/fcds-2025-0015"

# Table 1: the MLP auto-sklearn found per search L: three equal layers of N neurons, activation.
ARCHITECTURES = {
    "MLP0": {"L": 0, "N": 106, "activation": "tanh"},
    "MLP1": {"L": 1, "N": 176, "activation": "relu"},
    "MLP3": {"L": 3, "N": 51, "activation": "relu"},
    "MLP6": {"L": 6, "N": 38, "activation": "relu"},
    "MLP9": {"L": 9, "N": 25, "activation": "tanh"},
    "MLP12": {"L": 12, "N": 160, "activation": "tanh"},
    "MLP16": {"L": 16, "N": 111, "activation": "tanh"},
}

# Table 2: best mean accuracy without (L = 0) and with positional encoding, improvement %, best L.
COMPARISON_MLP = {
    "MLP0": (0.9667, 0.9668, 0.006, 1),
    "MLP1": (0.9558, 0.9664, 1.101, 3),
    "MLP3": (0.9501, 0.9626, 1.317, 3),
    "MLP6": (0.9408, 0.9485, 0.813, 3),
    "MLP9": (0.9497, 0.9529, 0.337, 3),
    "MLP12": (0.9630, 0.9706, 0.782, 2),
    "MLP16": (0.9665, 0.9665, 0.005, 1),
}

# Table 3: the NeRF-like networks (keys are our model names): without, with, improvement %, best L.
COMPARISON_NETS = {
    "NeRF": (0.9664, 0.9695, 0.324, 1),
    "NeRF_MLP": (0.9400, 0.9519, 1.268, 2),
    "NeRF_MLP+BN": (0.9456, 0.9671, 2.274, 5),
}

# Table 4: classical classifiers optimised at L = 3 (keys are our family names).
COMPARISON_OTHER = {
    "lda": (0.6159, 0.6428, 4.354, 18),
    "libsvm_svc": (0.6159, 0.6427, 4.343, 4),
    "gaussian_nb": (0.6853, 0.6967, 1.657, 1),
    "k_nearest_neighbors": (0.9049, 0.9229, 1.997, 1),
    "random_forest": (0.9599, 0.9519, -0.824, 1),
    "gradient_boosting": (0.9763, 0.9766, 0.029, 3),
}

SIMPLIFIED_FCL_ACCURACY = 0.947  # FCL on the simplified model scored against the precise model
SIMPLIFIED_TRIANGLES, PRECISE_TRIANGLES = 7_000, 91_000

# The paper's protocol, to state what a scaled profile changed.
# search.n_trials: the paper budgeted each search in wall time only (6 hours); ours count trials.
PROTOCOL = {
    "generate.n_train": 1_000_000,
    "encode.L": list(range(21)),
    "search.n_trials": "none (6 hours of wall time per search)",
    "search.max_samples": 200_000,
    "search.mlp_max_epochs": 512,
    "search.families.mlp": [0, 1, 3, 6, 9, 12, 16],
    "train.repeats": 10,
    "train.other_L": list(range(21)),
    "train.convergence.max_epochs": 200,
    "train.convergence.patience": "none (200 epochs, no early stopping)",
    "train.net_L": list(range(21)),
    "synthetic.repeats": 10,
    "synthetic.epochs": 200,
    "samplesize.sizes": "100,000 to 5,000,000",
}

# "Preliminary experiments in 2D space": mean test accuracy of the 2 x 32 MLP, raw (x, y) and encoded (L = 5).
SYNTHETIC_ACCURACY = (0.8899, 0.9919)

# "Dataset and training" (Fig. acc_vs_datano): train-test accuracy gap in % at these training rows.
SAMPLE_SIZE_GAP_PCT = {100_000: 1.41, 5_000_000: 0.05}

# The paper's "Training performance and inference time": its anchors for Fig. "times".
TIMING = {
    "simplified_faster_pct": 27,  # FCL on the simplified model vs the precise model, per configuration
    "mlp9_vs_fcl_precise": 6.6,  # its fastest model, one configuration per call, against precise FCL
    "batch100_speedup": 38,  # an MLP fed batches of 100 against one configuration per call, per configuration
}
