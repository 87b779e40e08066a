"""hyd_backstepping.jobs: the jobs: main job and baseline job."""
