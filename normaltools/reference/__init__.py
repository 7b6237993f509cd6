"""NumPy references: every compute path written again for clarity, not speed.

These modules are the ground truth the OpenCL kernels are tested against (and which are
themselves tested against closed-form math). They import NumPy (and SciPy where it helps) and
never the OpenCL runtime; each has the same signature as the public function it mirrors, without
the ``backend``/``queue`` arguments.
"""
