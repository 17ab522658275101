use "cycle_a.spec" as a  % E: [cycle]
% Used by the case import_cycle (tests/cases/imports.test), through cycle_a.spec.
