"""PettingZoo parallel envs and their Gymnasium views."""
