#!/usr/bin/env python3
"""Writes storm_export.pnpro and storm_export.pnml with Storm's own exporters (stormpy 2.0.0).

The net has inhibitor arcs, multiplicities, priorities, a 2-server and an
infinite-server transition. Storm's PNPRO exporter writes nservers="1" for every
timed transition, and its PNML exporter drops immediate priorities: the
importer tests pin down that we read what Storm actually writes.
"""
import stormpy, stormpy.gspn as g
b = g.GspnBuilder()
b.set_gspn_name("storm_export")
p0 = b.add_place(capacity=None, initial_tokens=2, name="buf")
p1 = b.add_place(capacity=None, initial_tokens=0, name="busy")
p2 = b.add_place(capacity=None, initial_tokens=1, name="idle")
p3 = b.add_place(capacity=None, initial_tokens=0, name="done")
t0 = b.add_timed_transition(priority=0, rate=1.5, name="arrive")
t1 = b.add_immediate_transition(priority=2, weight=3.0, name="start")
t2 = b.add_immediate_transition(priority=1, weight=1.0, name="skip")
t3 = b.add_timed_transition(priority=0, rate=2.0, num_servers=2, name="serve")
t4 = b.add_timed_transition(priority=0, rate=0.5, num_servers=None, name="flush")
# arrive: produces into buf, inhibited at 4 tokens
b.add_output_arc(t0, p0, 1)
b.add_inhibition_arc(p0, t0, 4)
# start: buf(2) + idle -> busy
b.add_input_arc(p0, t1, 2); b.add_input_arc(p2, t1, 1); b.add_output_arc(t1, p1, 1)
# skip: buf -> done, lower priority
b.add_input_arc(p0, t2, 1); b.add_output_arc(t2, p3, 1)
# serve: busy -> idle + done(2)
b.add_input_arc(p1, t3, 1); b.add_output_arc(t3, p2, 1); b.add_output_arc(t3, p3, 2)
# flush: done -> nothing, infinite server? single
b.add_input_arc(p3, t4, 1)
net = b.build_gspn()
g.export_gspn_pnpro_file(net, "storm_export.pnpro")
g.export_gspn_pnml_file(net, "storm_export.pnml")
print(net.get_number_of_places(), net.get_number_of_timed_transitions(), net.get_number_of_immediate_transitions())
