"""Analysis of designs: closed-loop runs, reports and the scheduler-in-the-loop co-simulation."""
