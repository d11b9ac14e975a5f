"""Trajectory metrics of thesis Ch. 4: association, alignment, ATE, RPE, scale error."""
