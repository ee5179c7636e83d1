"""A tiny geosparse plugin: the ``idw`` completion backend and the ``npz-folder`` dataset reader.

Installed (``pip install ./examples/plugin``), both appear by name in geosparse through the entry
points of ``pyproject.toml``; not installed, they are reached as
``py:geosparse_example.backend:InverseDistance`` and ``py:geosparse_example.dataset:open_npz_folder``
with the package's ``src`` folder on ``PYTHONPATH``.
"""
