"""The VIO over a log: its inputs (sources), calibration sources and the run of the filter."""
