<mujoco><worldbody><body><joint name='drive' type='hinge' range='0 1e11'/><geom size='0.1'/><site name='s' pos='1 0 0'/></body></worldbody></mujoco>
