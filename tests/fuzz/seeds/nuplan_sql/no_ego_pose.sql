DELETE FROM ego_pose;
