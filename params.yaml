# The single source of truth for the study. Every key is required; `python -m pipeline` rejects unknown
# keys, wrong types and out-of-range values (naming the key) before doing any work.
# The top-level sections are the default profile: the paper's study scaled to a 2-core machine
# (`make reproduce`: 10 paired repeats, within 2 hours on 2 cores: the report's Protocol section gives its stage times; resumable run
# by run). It cuts breadth, never convergence or repeats:
# MLP0 and MLP12 (paper) are the `scale` and `paper` profiles' (the report's "Scaled from the paper" lists them).
# `profiles:` at the bottom override only the keys that differ.

robot:
  urdf: null              # URDF path (relative to this file); null = bundled mobile UR5e + Robotiq 2F-85 on a KELO base, like the paper's robot
  packages: {}            # {NAME: folder} for package://NAME/... mesh paths, looked up before ROS_PACKAGE_PATH and installed Python packages
  joints: null            # configuration joints = classifier inputs, in this order; null = the URDF's revolute joints less the idle ones (idle_samples; the bundled robot: its 6 arm joints)
  ranges: null            # {joint: [low, high]} sampling range in rad; null or a missing joint = its URDF limits, or the 2 pi window around their midpoint where wider (the UR5e: the paper's [-pi, pi])
  acm_samples: 2000       # random samples MoveIt-style ACM building uses to find always-colliding pairs (MoveIt's default density order)
  acm_always_fraction: 0.95  # a pair colliding in at least this fraction of those samples is disabled (MoveIt Setup Assistant's rule)
  acm_seed: 0             # seed of those ACM samples, separate from the dataset's so the ACM stays fixed when the dataset changes
  idle_samples: 2000      # with joints: null, leave out a joint that moves no link of a checked pair, or whose re-drawing changes none of this many random labels (a wheel); 0 = keep every joint

generate:
  n_train: 56000          # balanced training rows (paper: 1,000,000); test/validation follow from split. 56k: 50,400 after the engine's 10% held-out cut
  split:                  # train:test:validation fractions, each split balanced 1:1 collision/free (paper: 70:20:10)
    train: 0.7
    test: 0.2
    validation: 0.1
  seed: 0                 # seed of the uniform samples and of the split shuffle; same seed, same dataset
  chunk_size: 20000       # configurations labelled per chunk: the unit of progress and of resuming after a kill
  max_draws: 5000000      # stop with an error after this many samples if a class is still short (a robot that almost never collides)

encode:
  L: [0, 1, 3]            # L grid (sin/cos pairs per joint; width 6(1+2L)); must hold 0 and every search L (paper: 0..20). 0 and the MLP search L only, to afford trainings to the stopping rule with 10 repeats (over [0, 1, 2, 3, 5], every MLP and network chose L = 1 on validation)

search:
  backend: smac           # smac (SMAC3 with auto-sklearn 0.15's spaces) | autosklearn (real auto-sklearn 0.15, make autosklearn-env) | paper (the paper's Table 1 MLPs, classical defaults)
  families:               # family: the L values it is searched at; each incumbent is then trained on the whole L grid
    mlp: [1, 3]           # the paper's MLP1, MLP3 (it searched 0, 1, 3, 6, 9, 12, 16; its best L for every MLP lie in 1-3). MLP0 (76 core-minutes of 10 repeats) is the paper profile's
    lda: [3]              # the paper searched every classical family at L = 3
    gaussian_nb: [3]
    random_forest: [3]
    k_nearest_neighbors: [3]
    libsvm_svc: [3]
    gradient_boosting: [3]
    xgboost: [3]          # not in the paper: XGBoost beside its gradient boosting
  n_trials: 30            # trial budget per search: a search that ends on trials repeats exactly (paper: 6 hours of wall time instead)
  family_trials:          # trial budget of the families whose trials are slow on 2 cores (the rest take n_trials)
    random_forest: 6      # ~17 s a trial (512 trees)
    libsvm_svc: 12
    gradient_boosting: 15
  walltime_s: null        # wall-clock safety net per search in s (and a third of it per trial); the report names any search it ended, as that one is not deterministic; null = none: trial budgets alone, so a loaded machine gives the same incumbents (400 s ended the MLP searches under load)
  max_samples: 8000       # training rows a search fits on, holdout 67/33 like auto-sklearn (paper: a 200k subset)
  mlp_max_epochs: 30      # epoch cap of MLP trials (auto-sklearn: 512); short trials buy more of them
  mlp_patience: 8         # MLP trials stop after this many epochs without improvement (auto-sklearn: 32 of 512); must be below the cap
  seed: 0                 # SMAC seed, plus L for the search at L (deterministic: with a trial budget a search repeats exactly)

train:
  repeats: 10             # trainings per (model, L), paired across L: repeat i of every L has seed i and the same rows (the paper's 10)
  repeats_of: {}          # train's model names -> fewer repeats where `repeats` of them do not fit (the report's "Scaled from the paper" lists each); {} = every model trains `repeats`
  subsample: 0.9          # share of the training split each repeat draws without replacement, with its seed (then train.max_samples caps it), so that deterministic models vary between repeats too (paper: every row, 10 seeds)
  paper_architectures: [3]  # the paper's Table 1 MLPs ("MLP3 (paper)") trained beside the searched ones; [] = none. MLP3 (PT-MLP3's and the sample-size network); MLP12 (its best, 44 core-minutes of 10 repeats) is the scale profile's
  other_L: [0, 1, 3]      # L values the classical families (Table 4) train at, a part of encode.L with 0: no encoding, the smallest, and the search's (a forest's fit grows with L: 14 s at L = 0, 62 s at L = 3)
  max_samples:            # training rows cap per family (missing: the whole training split)
    libsvm_svc: 10000     # kernel SVM is O(n^2) in memory and worse in time
    k_nearest_neighbors: 20000  # predicting costs rows x queries; 20k keeps a prediction of 24k rows near 10 s
  convergence:            # when an MLP or network stops (every one trains in PyTorch: pipeline.learning.nets.train_module), in epochs whatever its rows
    holdout: 0.1          # share of its training rows held out to watch its loss on (never the validation split)
    checks_per_epoch: 4   # held-out loss evaluations per epoch
    patience: 10          # epochs without a held-out loss improvement before the step is cut (or the run stops), keeping the best weights; null = none (the paper's protocol: max_epochs on every row). The sensitivity stage trains with twice this and twice the cap
    decays: 2             # plateaus met by going on from the best weights at a tenth of the step before the next one stops the run (as ReduceLROnPlateau); 0 = stop at the first. At a constant step, 10 more epochs of patience still moved single runs by 0.1-0.5 points
    max_epochs: 200       # cap (the paper's 200 epochs); the report gives the share of runs that reach it
  mlp_batch_size: null    # mini-batch of the scikit-learn MLP configurations; null = their own (auto-sklearn's min(200, rows))
  nets:                   # PyTorch networks (not searched: the paper fixes them) -> encoding frequencies to train each with: fixed (2^k pi) and/or learned
    mlp_torch: [fixed, learned]    # the Table 1 MLP of net_mlp in PyTorch (PT-MLP3), to test learned frequencies on a small net. The paper's 256-wide networks (nerf, nerf_mlp, nerf_mlp_bn) are in the paper and smoke profiles only: trained to the stopping rule, 10 repeats of NeRF_MLP+BN alone cost ~2 hours on 2 cores
  net_mlp: 3              # mlp_torch's architecture: the paper's MLP3 (3 x 51, ReLU)
  net_L: [0, 1]           # L values the networks train at, a part of encode.L with 0 (paper: 0..20; its best L for them: 1, 2, 5). 1 only, to afford trainings to the stopping rule with 10 repeats (over [0, 1, 2], every network chose L = 1 on validation)
  net_batch_size: 512     # Adam mini-batch (the paper does not say)
  net_learning_rate: 0.001  # Adam's step (the paper does not say; Adam's and TensorFlow's default)

sensitivity:              # convergence shown, not asserted: the MLP and network tables' models retrained at L = 0 and at their chosen L under a longer rule
  factor: 2               # train.convergence's patience and max_epochs times this
  repeats: 3              # train's first repeats (same seeds, same rows), paired with train's runs
  tolerance: 0.001        # a row is converged when the mean change of its test accuracy is under this (0.1 points) and its 95 % interval holds 0
  models: null            # train's names; null = every model of the MLP and network tables (the paper's Tables 2 and 3)

export:
  target_fnr: 0.005       # the safe threshold: the largest whose validation false-negative rate has a one-sided upper confidence bound (Clopper-Pearson) at most this (0.5% of collisions predicted free)
  cascade_fpr: 0.01       # the cascade's high threshold: the smallest whose validation false-positive rate has a one-sided upper bound at most this (above it the model answers "collision" without asking the exact checker)
  confidence: 0.95        # confidence of both bounds (on validation, where the threshold is chosen; the same bound is reported on test)
  pool:                   # checkers at the paper's scale: XGBoost's incumbent and the MLP with the fewest weights retrained on a fresh FCL-labelled pool
    rows: 1000000         # balanced training rows (the paper's dataset: ~1.7M draws to label); 0 = none
    seed: 2               # seed of its samples (generate.seed: the main dataset's; samplesize.seed: its pool's)

timing:
  n_configs: 2000         # test configurations each exported model answers one per call (and in batches)
  n_fcl: 500              # of those, the ones FCL answers one per call (it is ~100x slower than a model)
  batch: 100              # batch size of the batched timing (the paper's)
  max_seconds: 10         # time cap per checker and measurement: a slow one (KNN over all training rows) is timed on fewer calls
  segment_step: 0.05      # rad between the configurations verified along a joint-space segment (largest joint change): a planner's edge resolution

synthetic:                # the paper's "Preliminary experiments in 2D space": x, y in [0, 1], collision inside any of random circles
  n_samples: 100000       # uniform points, split like generate.split (paper: 100,000)
  n_circles: 25           # circles of the field (centres uniform in [0, 1]^2, radii uniform in `radius`): about half the square inside one
  radius: [0.02, 0.15]    # smallest and largest radius: several sizes, the small ones the fine detail a raw-input MLP misses
  seed: 0                 # seed of the circles and the points; same seed, same field
  L: 5                    # encoding of the encoded model: 2 (1 + 2L) = 22 inputs (the paper's)
  hidden: [32, 32]        # hidden layer widths (the paper's: two of 32)
  activation: relu        # relu | tanh (the paper does not say)
  repeats: 5              # trainings per input, differing in seed (paper: 10 for its loss curves)
  epochs: 100             # Adam epochs, no early stopping (paper: 200); ~0.2 s an epoch here
  batch_size: 512         # mini-batch (the paper does not say)
  learning_rate: 0.001    # Adam's step

samplesize:               # the paper's Fig. "acc_vs_datano": train and test accuracy against training rows
  sizes: [1000, 2000, 5000, 10000, 20000, 50000, 100000]  # training rows (balanced), a fresh FCL-labelled pool (paper: 100k to 5M; 200k to 1M rows are the scale profile's)
  trials: 2               # trainings per (size, L), differing in seed (the paper: 5)
  net_mlp: 3              # architecture: the paper's Table 1 MLP3, 3 x 51 ReLU (the paper's: MLP1, 3 x 176, about 3x slower a fit at 1M rows); its best L is train's for MLP3 (paper), so it must be in train.paper_architectures
  batch_size: 512         # mini-batch, as train.net_batch_size; each training stops by train.convergence, as the train stage's
  learning_rate: 0.001    # Adam's step, as train.net_learning_rate
  seed: 1                 # seed of the pool's samples (generate.seed's draws are the main dataset's); test and validation are generate's splits
  extrapolate_to: 1000000 # training rows the test-accuracy curve is extrapolated to (the paper's dataset: 1M); where a size reaches it, the report gives the measurement
  scale_models: []        # models retrained on the whole pool at L = 0 and at their best encoded L (train's names); [] = none: the gain at 1M rows is the paper-scale profile's
  scale_repeats: 3        # paired repeats of each (seed i at both L), for the paired t-test; every repeat fits the whole pool, so only seeded models (MLPs, XGBoost) vary

cspace:                   # the paper's Fig. "configuration_space": a 2-joint slice, the other joints at 0
  joints: null            # the two joints of the map (x, y); null = the 2nd and 3rd configuration joints (the paper's theta2 x theta3), or the first pair whose grid holds collisions where theirs holds none
  resolution: 150         # grid points per joint over its sampling range (22,500 FCL checks)
  models: [KNN3, MLP3, PT-MLP3]  # trained models (train's names), each raw (L = 0) and encoded (its L chosen on validation): repeat 0's fitted model, as train kept it

planning:                 # beyond the paper: the checkers inside OMPL's RRTConnect, and the learned logit's gradient at work
  queries: 30             # start/goal pairs, the same for every checker: both free (FCL, precise model), the straight edge between them colliding
  query_radius: 1.0       # rad per joint between a start and its goal (goals uniform in that box, inside the ranges)
  seed: 0                 # seed of the queries, of OMPL's sampler and of the rejection baseline's draws
  time_limit: 2.0         # s per RRTConnect query (a failed query costs this much)
  simplify_limit: 0.5     # s cap of OMPL's path simplification, timed apart from planning
  resolution: 0.05        # rad (joint-space distance) between the states checked on an edge: OMPL's state-validity resolution
  recheck_step: 0.01      # rad per joint between the states FCL on the precise model re-checks on every returned path
  first_threshold: 0.5    # probability at which the learned-first edge validator calls an edge colliding (coal confirms every edge it calls free), and the repair's target
  repair:                 # colliding configurations moved to free ones: descent on the logit (fastest MLP; best with a gradient) against rejection sampling
    configs: 50           # colliding test configurations
    margin: 1.0           # logit units below the logit of first_threshold the descent aims for (doubled each round FCL disagrees)
    step: 0.02            # rad per gradient step, along the normalised gradient
    max_steps: 300        # gradient steps per round before a configuration is given up
    rounds: 4             # rounds of descent, FCL confirming after each
    radius: 0.02          # the baseline's first half-width (rad) of its sampling box, doubled each time no draw is free
    max_radius: 1.28      # ... up to this half-width (then it gives up)
    samples: 32           # the baseline's draws per configuration and radius
  trajopt:                # CHOMP-style: a straight path bent by the fastest MLP's logit as collision cost plus a smoothness term
    queries: 30           # the first planning queries optimised (compared with RRTConnect + simplification on the same)
    waypoints: 16         # interior waypoints
    subdivisions: 4       # model states per segment in the collision cost
    iterations: 300       # Adam steps at most (it stops once the model calls the whole path free)
    learning_rate: 0.02   # Adam's step (rad)
    smoothness: 0.1       # weight of the squared segment lengths
    margin: 1.0           # logit units below the logit of the model's safe threshold the path aims for (the model plans alone)
execution:
  backend: local          # local (joblib on this machine's cores) | dask (Dask distributed: a LocalCluster, or scheduler_address)
  scheduler_address: null # tcp://host:8786 of an existing Dask scheduler (backend dask); null = start a LocalCluster
  n_jobs: -1              # worker processes for labelling, searches and trainings; -1 = all cores
  device: auto            # where the PyTorch trainings run: auto (CUDA when torch sees it, else the CPU, one thread per worker) | cpu | cuda

report:
  alpha: 0.05             # significance level of the paired t-test, best encoded L against L = 0 over the repeats, after Holm's correction within each table
  loss_L: 1               # L of the robot's loss-curve panel: PT-MLP (the paper's MLP3) raw against encoded at this L (the paper's: 3); one of train.net_L

profiles:
  smoke:                  # the whole pipeline in about a minute (the tests run it)
    robot:
      acm_samples: 300
    generate:
      n_train: 2000
      chunk_size: 2000
    encode:
      L: [0, 1, 3]
    search:
      families: {mlp: [0, 1], lda: [1], gaussian_nb: [1], k_nearest_neighbors: [1]}
      n_trials: 3
      family_trials: {}
      walltime_s: null    # trial budgets only: the tests compare two runs
      max_samples: 1000
      mlp_max_epochs: 5
      mlp_patience: 2
    train:
      repeats: 2
      paper_architectures: [3]
      other_L: [0, 1]
      max_samples: {}
      convergence: {holdout: 0.1, checks_per_epoch: 4, patience: 8, decays: 1, max_epochs: 40}
      nets: {nerf: [fixed], nerf_mlp: [fixed], nerf_mlp_bn: [fixed], mlp_torch: [fixed, learned]}  # every network, so the tests train each
      net_L: [0, 1]
    sensitivity:
      repeats: 2
      models: [MLP3 (paper), PT-MLP3]
    export:
      target_fnr: 0.005
      confidence: 0.95
      pool: {rows: 6000, seed: 2}
    timing:
      n_configs: 200
      n_fcl: 50
      max_seconds: 2
    synthetic:
      n_samples: 4000
      repeats: 2
      epochs: 5
    samplesize:
      sizes: [200, 500, 1000]
      batch_size: 128   # a few updates an epoch on the smoke sizes
      trials: 2
      net_mlp: 3
      scale_models: [MLP3 (paper), KNN1]
      scale_repeats: 2
    cspace:
      resolution: 12
      models: [KNN1, MLP1, NeRF_MLP+BN]
    planning:
      queries: 4
      time_limit: 1.0
      simplify_limit: 0.2
      repair: {configs: 8, margin: 1.0, step: 0.02, max_steps: 100, rounds: 2, radius: 0.02, max_radius: 0.64, samples: 16}
      trajopt: {queries: 2, waypoints: 8, subdivisions: 3, iterations: 50, learning_rate: 0.02, smoothness: 0.1, margin: 1.0}
    report:
      loss_L: 1
  scale:                  # the paper's rows at its scale (`make scale`, results/scale/): 1,000,000 training rows, the paper's MLP3 and MLP12 and XGBoost's incumbent under the stopping rule (its convergence measured by the sensitivity stage), 10 paired repeats (MLP12: 3). About 21 core-hours (docs/scaling.md): a 16-core machine or Dask cluster (execution.backend: dask), or several resumed runs; resumable run by run; with execution.device: auto it trains on a GPU where torch sees one
    generate:
      n_train: 1000000
      max_draws: 20000000
    search:
      families: {xgboost: [3]}  # XGB3 (the paper's best classical model is its gradient boosting); the MLPs are the paper's Table 1 architectures
    train:
      subsample: 1.0      # every training row, as the paper: its repeats differ in their seeds
      paper_architectures: [3, 12]
      repeats_of: {MLP12 (paper): 3}  # the issue's minimum: one MLP12 fit at 1M rows took 2.4x MLP3's (2,023 s against 838 s, one core; benchmarks/bench_scale_units.py)
      max_samples: {}
      nets: {}
    sensitivity:
      repeats: 3
    export:
      pool: {rows: 0, seed: 2}  # the checkers train on the 1M rows themselves
    samplesize:
      sizes: [10000, 50000, 100000, 200000, 500000, 1000000]  # the curve to the paper's 1M rows under the same rule
    cspace:
      models: [MLP3 (paper), XGB3]
  paper:                  # the paper's protocol; needs a cluster (set execution.scheduler_address)
    generate:
      n_train: 1000000
      max_draws: 50000000
    encode:
      L: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
    search:
      families: {mlp: [0, 1, 3, 6, 9, 12, 16], lda: [3], gaussian_nb: [3], random_forest: [3], k_nearest_neighbors: [3], libsvm_svc: [3], gradient_boosting: [3], xgboost: [3]}
      walltime_s: 21600   # 6 hours per model, as the paper (wall-clock budgeted: not deterministic)
      n_trials: null
      family_trials: {}
      max_samples: 200000
      mlp_max_epochs: 512
      mlp_patience: 32
    train:
      repeats: 10
      paper_architectures: [0, 1, 3, 6, 9, 12, 16]
      other_L: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
      max_samples: {}
      convergence: {holdout: 0.1, checks_per_epoch: 4, patience: null, decays: 0, max_epochs: 200}  # the paper's: 200 epochs on every row, no early stop
      nets: {nerf: [fixed], nerf_mlp: [fixed], nerf_mlp_bn: [fixed, learned], mlp_torch: [fixed, learned]}
      net_L: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
    synthetic:
      repeats: 10
      epochs: 200
    samplesize:
      sizes: [100000, 200000, 500000, 1000000, 2000000, 5000000]
      trials: 5
      net_mlp: 1          # the paper's sample-size network, 3 x 176 ReLU
    cspace:
      resolution: 300
    execution:
      backend: dask
