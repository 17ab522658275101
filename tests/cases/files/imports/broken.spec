% Used by the case import_of_a_file_with_errors (tests/cases/imports.test): its error is reported
% here, and the case's `use` line says the file has errors.
constant k : real = "fast"  % E: [type]
