DROP TABLE scenario_tags;
