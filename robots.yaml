# The study across robots (`make robots`, pipeline/studies/robots_study.py): does positional encoding's gain hold
# beyond the paper's robot? Every robot runs generate -> encode -> search -> train with the shared params
# below (overrides of params.yaml's default profile) into results/robots/<robot>/.
robots:                    # name -> its `robot` section (package:// URDFs resolve like the meshes: robot.packages, ROS_PACKAGE_PATH, ament index, installed packages)
  ur5e-mobile: {urdf: null}  # the bundled mobile UR5e + Robotiq 2F-85 on a KELO base (the paper's kind of robot)
  panda: {urdf: "package://example-robot-data/robots/panda_description/urdf/panda.urdf"}     # Franka Panda, its 7 arm joints (the prismatic fingers stay at their default)
  xarm7: {urdf: "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf"}       # UFACTORY xArm 7: 6 of its 7 joints (joint1, the base turn, is idle: re-drawing it changed no label)
  kinova: {urdf: "package://example-robot-data/robots/kinova_description/robots/kinova.urdf"}  # Kinova Jaco 2 (j2s6s200, 6 joints), joint limits wider than pi
  tiago:                   # PAL TIAGo, a mobile manipulator: its 7 arm joints (its default 47 include the wheels and the hand's, 85 % colliding)
    urdf: "package://example-robot-data/robots/tiago_description/robots/tiago_no_hand.urdf"
    joints: [arm_1_joint, arm_2_joint, arm_3_joint, arm_4_joint, arm_5_joint, arm_6_joint, arm_7_joint]
planning: [ur5e-mobile, panda, tiago]  # robots that also plan (export + planning): coal alone against the lightest MLP in front of coal
params:                    # shared by every robot: the same rows, grid, repeats and models
  generate: {n_train: 56000}  # training rows per robot (70:20:10 as usual), the tables' count: the bundled robot's gain appears near 50,000 (samplesize)
  encode: {L: [0, 1, 3]}  # the main tables' classical grid: no encoding, the smallest, the search's (every best L on the bundled robot is 1); 10 paired repeats of L 0-5 on five robots do not fit a session on 2 cores
  search:
    families: {xgboost: [0]}  # the booster, searched once at L = 0 and trained at every L of train.other_L
    n_trials: 12
  train:
    repeats: 10             # the paper's 10, paired (repeat i: seed i and the same rows at every L)
    paper_architectures: [3]  # the paper's MLP3 (3 x 51, ReLU) in the PyTorch engine
    other_L: [0, 1, 3]
    nets: {}               # none: NeRF_MLP (~90 s a fit) was most of the cost, and 10 paired repeats of it on five robots do not fit a session on 2 cores; the main tables test the networks
    net_L: [0, 1]          # (no network trains; report.loss_L must be one of these)
  export: {pool: {rows: 0, seed: 2}}  # no paper-scale checkers per robot: planning uses the exported models
  report: {loss_L: 1}      # must be one of train.net_L (the robots study uses none of the report)
models: [XGB0, MLP3 (paper)]  # compared per robot: L = 0 against the L chosen on validation
alpha: 0.05                # significance level of the paired t-tests after Holm's correction over the study's table
