"""Robot models authored for the paper's examples.

The URDFs here are generated from the parameter files in ``params/`` (facts extracted from public
URDFs) and committed, so loading a model needs neither PyYAML nor the generator.
"""
