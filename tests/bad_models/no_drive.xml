<mujoco><worldbody><body><joint name='j' type='hinge'/><geom size='0.1'/><site name='s' pos='1 0 0'/></body></worldbody></mujoco>
