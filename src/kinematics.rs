//! The cable robot: inverse and forward kinematics of the point robot and the box robot.
