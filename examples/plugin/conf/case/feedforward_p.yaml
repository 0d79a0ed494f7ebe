# A plug-in controller: it asks for the plant by naming it in its constructor.
_target_: motor_plugin.FeedforwardP
name: feedforward_p
gain: 0.002
