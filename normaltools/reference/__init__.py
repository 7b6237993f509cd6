"""NumPy references: every compute path written again for clarity, not speed.

These modules are the ground truth the OpenCL kernels are tested against (and which are
themselves tested against closed-form math). They import NumPy (and SciPy where it helps) and
never the OpenCL runtime. They take data the public functions have already validated and
normalized (heights in [0, 1] as float64, a chosen channel, unit normals), with the options of
the public function they mirror, minus ``backend``/``queue`` and input handling.
"""
