"""hybrid-drake: hybrid driving-stepping-jumping control of a wheeled quadruped on Drake."""
