"""The presets' tables (:func:`granel.model.scenario.preset` builds a scenario from them): each preset's
geometry at each size, its protocol, and the flow times, as plain data."""

#: preset -> size -> geometry and protocol changes from the defaults.
#: Reduced sizes keep d, the 6d slit, the 8d depth, the pusher speed and the
#: 7.5d frozen layer; they shrink width and height, and rain instead of pour.
GEOMETRY = {
    "tall-silo": {
        "paper": dict(width=50.0, n_particles=55_000, fill_top=160.0),
        "quick": dict(width=20.0, n_particles=6_000, fill_top=100.0),
        "demo": dict(width=12.0, n_particles=2_000, fill_top=60.0),
    },
    "wide-silo": {
        "paper": dict(width=150.0, n_particles=100_000, fill_top=160.0),
        "quick": dict(width=40.0, n_particles=10_000, fill_top=90.0),
        "demo": dict(width=24.0, n_particles=4_000, fill_top=60.0),
    },
}
GEOMETRY["wide-push"] = GEOMETRY["wide-silo"]
#: the worked example of a new container (docs/extending.md): walls at 30 degrees from vertical onto the 6d slit
GEOMETRY["wedge-hopper"] = {
    "paper": dict(width=50.0, n_particles=40_000, fill_top=160.0, hopper_angle=30.0),
    "quick": dict(width=20.0, n_particles=4_000, fill_top=100.0, hopper_angle=30.0),
    "demo": dict(width=12.0, n_particles=1_500, fill_top=60.0, hopper_angle=30.0),
}

#: the linear split-bottom cell, sliding at 0.5 d/tau: a layer about H = 10, 16 and 24 d high (n = H W depth
#: 0.62 / (pi/6)), about 2.5 times as wide as high (the demo's zone, W about 3 d at its top, keeps over 3 W
#: from the held wall layers: docs/validation.md); its flow runs longer than the silos'
#: (:data:`SPLIT_FLOW_TIME`): the zone takes a shear of a few to form
GEOMETRY["split-bottom"] = {
    "paper": dict(width=60.0, n_particles=13_600, fill_top=90.0),
    "quick": dict(width=40.0, n_particles=6_050, fill_top=70.0),
    "demo": dict(width=24.0, n_particles=2_270, fill_top=50.0),
}
SPLIT_FLOW_TIME = {"paper": 120.0, "quick": 60.0, "demo": 30.0}

#: the inclined chute (Silbert et al., PRE 64, 051302, 2001: x and y periodic, a rough base of fixed spheres,
#: H = N d^2 / A = 40 on 20 d x 10 d): 20 d along the flow, the 8 d depth, a layer H = n / (20 x 8) = 10, 20
#: and 40 d, at 24 degrees (inside their steady range at H = 40); rough base: centres below 1.2 d (their
#: fixed slice is about 1.2 d thick). It settles with friction: the demo's layer settled frictionless stayed at
#: rest at 24, 26 and 28 degrees (a packing denser than the flow's must dilate first); settled at mu 0.5 it flows
#: at 24 (docs/validation.md). The flow runs until the layer's mean speed is steady
GEOMETRY["inclined-chute"] = {
    "paper": dict(width=20.0, n_particles=6_400, fill_top=90.0, angle=24.0, rough_layer=1.2),
    "quick": dict(width=20.0, n_particles=3_200, fill_top=60.0, angle=24.0, rough_layer=1.2),
    "demo": dict(width=20.0, n_particles=1_600, fill_top=40.0, angle=24.0, rough_layer=1.2),
}
CHUTE_FLOW_TIME = {"paper": 400.0, "quick": 200.0, "demo": 150.0}

PROTOCOL = {
    "tall-silo": dict(flow="drain", pour_rate=123.0),
    "wide-silo": dict(flow="drain", pour_rate=379.0),
    "wide-push": dict(flow="push", pour_rate=379.0),
    "wedge-hopper": dict(flow="drain", pour_rate=123.0),
    "split-bottom": dict(flow="split-bottom", pour_rate=123.0),
    "inclined-chute": dict(flow="chute", pour_rate=123.0, settle_friction=0.5),
}
FLOW_TIME = {"paper": 100.0, "quick": 10.0, "demo": 4.0}
#: the frictionless settling ends at the study's bulk phi at the paper size (Protocol.settle_phi)
SETTLE_PHI = {"paper": 0.635, "quick": 0.0, "demo": 0.0}
#: the fast fill's gas (Protocol.fast_gas_phi): the paper size keeps the 0.22 its fill was measured with
FAST_GAS_PHI = {"paper": 0.22, "quick": 0.27, "demo": 0.27}

