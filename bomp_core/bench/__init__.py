"""The bench (`bomp bench`): methods, scene families, scaling, the paper's table. Application code:
the library never imports it (tests/test_layers.py)."""
