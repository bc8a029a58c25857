"""``python eval/run_benchmark.py``: the manipulation benchmark's command (the same as ``articulated-goal-benchmark``;
its code is ``eval/benchmark/run_benchmark.py``)."""

from articulated_goal.eval.benchmark.run_benchmark import main

if __name__ == "__main__":
    main()
