"""What a granular system is, as validated data: a snapshot (:mod:`~granel.model.frame`), the contact law
(:mod:`~granel.model.contact_law`), the containers (:mod:`~granel.model.geometry`) and a whole simulation's
description (:mod:`~granel.model.scenario`)."""
