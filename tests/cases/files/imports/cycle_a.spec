use "cycle_b.spec" as b  % E: [import] cycle_b.spec has errors
% Used by the case import_cycle (tests/cases/imports.test): cycle_a uses cycle_b, which uses cycle_a.
