"""Decision: the pick model (``p2ag.decision.pick``) and grasp planning (``p2ag.decision.grasp``)."""
