"""The course autograder: a pytest plugin, a process sandbox for student code, and feedback helpers.

Layout
------
- ``wire``     message format between the grader and a worker process (JSON + ``.npy`` bytes, never pickle)
- ``worker``   the worker process: imports one student module and runs trusted probes on it
- ``probes``   the trusted functions that run inside a worker (call a function, train a critic, ...)
- ``sandbox``  the grader side: one worker per (submission, module), timeouts, memory cap, restarts
- ``feedback`` ``Feedback`` (the only failure a student sees) and checks that say expected vs got
- ``plugin``   pytest hooks: ``--impl``, ``--gradescope-json``, markers, the points table
"""

#: Points per question; the handout states these. The plugin checks that a full run adds up to them.
QUESTION_POINTS = {"q1": 15, "q2": 15, "q3": 25, "q4": 15, "q5": 15, "q6": 15}

#: Student module each question grades (a broken module costs only its own question).
QUESTION_MODULES = {
    "q1": "sampling",
    "q2": "bayes",
    "q3": "critic",
    "q4": "policy",
    "q5": "l2",
    "q6": "rewards",
}
QUESTION_TITLES = {
    "q1": "Future states (sampling.py)",
    "q2": "Bayes-optimal ratio (bayes.py)",
    "q3": "Contrastive critic (critic.py)",
    "q4": "Policy extraction (policy.py)",
    "q5": "L2 geometry (l2.py)",
    "q6": "Beyond one goal (rewards.py)",
}
