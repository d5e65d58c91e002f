"""Validation tools, kept apart from the pipeline they check: the NumPy twin of every
GPU pass (`twin`, a package with a module per pass), ray-traced ground truth
(`raytrace`; its Embree scene and primary rays in `ray_scene`, its AO rays in
`ao_rays`), closed-form AO of simple scenes (`closed_form`; the formulas in
`closed_form_ao`), the sampling helpers these share (`sampling`), and the test and
benchmark scenes (`scenes`)."""
