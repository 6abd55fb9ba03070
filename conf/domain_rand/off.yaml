# @package _global_
# No domain randomisation (the noise levels of env.noise as given: off by default).
