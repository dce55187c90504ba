"""Demonstration datasets: the on-disk format (``format``), batched collection with rendering
(``collect``, ``a2a collect``) and training-batch loaders (``loaders``)."""
