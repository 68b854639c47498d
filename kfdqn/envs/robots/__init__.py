"""envs/robots"""
