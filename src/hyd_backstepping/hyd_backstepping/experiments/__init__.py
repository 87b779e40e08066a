"""hyd_backstepping.experiments: experiments on the rig: the operator session, runs, their results and plots."""
