"""The experiment harness behind ``spec-run``: compiles (or imports) an agent's module, builds the
MuJoCo world, runs the scheduler in simulated time and writes metrics, trace and figures.

It is the one place that may import both the compiler and the runtime: the compiler stays free of
simulators and the runtime free of the compiler.
"""
