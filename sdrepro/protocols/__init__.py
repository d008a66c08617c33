"""The paper's simulation protocols as library functions (section 3 of the paper).

Each protocol takes typed inputs, drives the run store (:mod:`sdrepro.runs`) and
returns a results object; reproduction scripts only parse arguments, call one
protocol and one evaluator, plot and write.
"""
