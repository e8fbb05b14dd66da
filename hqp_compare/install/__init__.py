"""What ``pip install`` runs besides copying the package: the paper case's kernels compiled
into it (:mod:`.build_step`, which setuptools loads, and :mod:`.precompile`, which it runs)."""
