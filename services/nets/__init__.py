"""The network maths the services share: PointNet++ and its compiled sampling kernel, the GCN, BR-Prior-Net,
SR-Net, their configs and fast inference path. Pure torch: nothing here imports a service package
(the model service trains and serves these networks; the orchestrator's actor-critic reuses the GCN and its
interaction-exploration baseline the encoder).
"""
