# A Ray cluster on Kubernetes (KubeRay's RayCluster) for the steps that use one: EXPLORE on rollout
# actors and BR training on Ray Train workers (docs/scale-out.md). The services themselves run as they
# do in compose; point the orchestrator and the model service at this cluster with
#   IFR_RAY_ADDRESS=ray://ifr-ray-head-svc:10001
# Every pod runs the project's base image with Ray in it, so actors and workers import the same code as
# the services: docker build -f services/stack/base.Dockerfile --build-arg EXTRAS="[ray]"
#   -t ifr-explore-base-ray:0.1.0 .   Needs the KubeRay operator (ray.io/v1 CRDs).
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: ifr-ray
  labels: {app.kubernetes.io/part-of: ifr-explore}
spec:
  rayVersion: "2.60.0"  # the ray[train] version pyproject.toml pins
  headGroupSpec:
    serviceType: ClusterIP
    rayStartParams:
      dashboard-host: "127.0.0.1"  # the dashboard stays inside the pod
      num-cpus: "0"  # the head schedules; actors and train workers run on the workers
    template:
      spec:
        containers:
          - name: ray-head
            image: ifr-explore-base-ray:0.1.0
            env:
              - {name: OMP_WAIT_POLICY, value: PASSIVE}
            ports:
              - {containerPort: 6379, name: gcs}
              - {containerPort: 10001, name: client}
            resources:
              requests: {cpu: "1", memory: 2Gi}
              limits: {cpu: "1", memory: 2Gi}
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 1
      maxReplicas: 8
      rayStartParams:
        num-cpus: "2"
      template:
        spec:
          containers:
            - name: ray-worker
              image: ifr-explore-base-ray:0.1.0
              env:
                - {name: OMP_WAIT_POLICY, value: PASSIVE}
                # env and the model service, which rollout actors call over HTTP (the compose names)
                - {name: IFR_ENV_URL, value: "http://env:8001"}
                - {name: IFR_MODEL_URL, value: "http://model:8002"}
              resources:
                requests: {cpu: "2", memory: 6Gi}
                limits: {cpu: "2", memory: 6Gi}
