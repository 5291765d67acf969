"""How good a goal-conditioned reward is: the reward-benchmark harness around the reward the method trains with
(lerobot_gcvrl/rewards/).

    reward_quality.py   value-order rho and the success gap of a reward on clips (`Clip`), their plots and tables
    eval_episodes.py    clips from demo datasets, state-interpolated door episodes and random-policy episodes
    object_progress.py  object-progress clips: the task's object moves to its goal while the hand takes demo poses
    videos.py           the training videos of `lerobot-gcvrl-train-vip`, made from those clips
    heldout.py          the fixed held-out set (expert, BC, random, partial episodes stored as sim states)
    benchmark.py        the metrics of a reward model on it (rho with true progress, AUCs, pair accuracy)
    report.py           results/rewards/<task>.json and the README table rewritten from them
"""
