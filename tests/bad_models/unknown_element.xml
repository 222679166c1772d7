<mujoco><worldbody><bogus/></worldbody></mujoco>
