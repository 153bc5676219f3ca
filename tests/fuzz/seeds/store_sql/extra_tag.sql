INSERT INTO scenario_tags SELECT id, 'extra' FROM scenarios;
