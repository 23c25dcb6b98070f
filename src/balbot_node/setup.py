from setuptools import find_packages, setup

package_name = 'balbot_node'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='balbot maintainers',
    maintainer_email='maintainers@balbot.dev',
    description=(
        'What the balbot nodes and the programs that talk to them share over rclpy: the loop readiness '
        'contract, a graph client, real-time scheduling and the operator command.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'op = balbot_node.operator:main',
        ],
    },
)
