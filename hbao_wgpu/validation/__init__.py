"""Validation tools, kept apart from the pipeline they check: the NumPy twin of every
GPU pass (`twin`), ray-traced ground truth (`raytrace`), closed-form AO of simple
scenes (`closed_form`), the sampling helpers these share (`sampling`), and the test
and benchmark scenes (`scenes`)."""
