"""hyd_backstepping.reference: reference trajectories and the generator that streams them."""
