"""Test oracles: ground-truth generators and simulators that the tests, the benchmarks and
``tire-start synth`` check the product against.

They are kept independent of the model code they check: :mod:`.truth` integrates the physical
equations of contract §1 with its own classical RK4 (not the product's discretisation, recursion or
stepper), and :mod:`.input_bags` writes bags through the bag layer's writer only. What they share
with the product on purpose is stated where it is used (the warm-up laws of ``tire/``, which the
truth of a tire warm-up must follow). Nothing in the product imports this package except the
``synth`` subcommand.
"""
