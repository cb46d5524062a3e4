"""The state-based pipeline: adversarial curiosity against MAX-style ensemble exploration.

Pure torch + gymnasium + mujoco (no LeRobot): ``models`` (probabilistic MLP ensemble and the
(s, a, s') discriminator), ``utilities`` (JRD, TVAX, JDRX, PERX, adversarial), ``envs``
(HalfCheetah with action noise, the ant U maze), ``sac`` (the planner in the imagined MDP),
``explore`` (MAX's loop), ``experiment`` + ``report`` (the sweep). Modules import lazily: ``import
lerobot_advcurio.experiments.state.models`` pulls in torch only.
"""
