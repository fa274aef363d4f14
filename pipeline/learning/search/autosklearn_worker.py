"""Runs inside the Python 3.9 auto-sklearn 0.15 environment (never imported by the pipeline itself).

usage: python autosklearn_worker.py DATA.npz FAMILY WALLTIME_S SEED OUT.json TMP_DIR
One classifier, feature_preprocessor=no_preprocessing, no ensemble (the single best model), holdout
67/33, accuracy, no meta-learning (the search starts from the default configuration, like our SMAC).
Writes the incumbent in auto-sklearn's own names; the parent maps them onto our space.
"""

import json
import sys
import time

import numpy as np


def main(data, family, walltime, seed, out, tmp):
    """Search `family` on DATA.npz (X, y) for `walltime` s; write the best successful trial's configuration,
    its holdout accuracy, the trial count, seconds and every trial's history as JSON to `out`."""
    import autosklearn.classification
    import autosklearn.metrics

    with np.load(data) as z:
        X, y = z["X"], z["y"].astype(int)
    start = time.time()
    automl = autosklearn.classification.AutoSklearnClassifier(
        time_left_for_this_task=int(walltime),
        per_run_time_limit=max(10, int(walltime) // 3),
        initial_configurations_via_metalearning=0,
        ensemble_class=None,
        include={"classifier": [family], "feature_preprocessor": ["no_preprocessing"]},
        resampling_strategy="holdout",
        metric=autosklearn.metrics.accuracy,
        seed=int(seed),
        n_jobs=1,
        memory_limit=4096,
        tmp_folder=tmp,
        delete_tmp_folder_after_terminate=True,
    )
    automl.fit(X, y)
    res = automl.cv_results_
    history, best, best_score = [], None, -1.0
    for i, (params, score, status, fit_time) in enumerate(
        zip(res["params"], res["mean_test_score"], res["status"], res["mean_fit_time"])
    ):
        params = {k: (v.item() if hasattr(v, "item") else v) for k, v in params.items()}
        history.append(
            {
                "config_id": i + 1,
                "accuracy": float(score),
                "seconds": float(fit_time),
                "status": str(status),
                "config": json.dumps(params, default=str),
            }
        )
        if status == "Success" and score > best_score:
            best, best_score = params, float(score)
    if best is None:
        raise SystemExit(f"auto-sklearn finished no successful trial for {family}")
    with open(out, "w") as f:
        json.dump(
            {
                "config": best,
                "val_accuracy": best_score,
                "n_trials": len(history),
                "seconds": time.time() - start,
                "history": history,
            },
            f,
            default=str,
        )


if __name__ == "__main__":
    main(*sys.argv[1:])
