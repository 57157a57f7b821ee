"""An example rigctl bench backend in a package of its own (``--backend example``).

rigctl finds ``ExampleRig`` through this package's entry point in the group ``rigctl.backends``
(``pyproject.toml``); ``docs/backends.md`` in the rigctl repository explains each part.
"""

from rigctl_backend_example.backend import ExampleRig

__all__ = ["ExampleRig"]
